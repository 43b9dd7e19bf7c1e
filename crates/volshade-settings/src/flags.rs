//! The flags that describe a rendering — the input and how it is read,
//! the view, the shading, the lights and cut-aways, the blend — as clap
//! structures shared by every front end (the `volshade` program, the Python
//! binding, `volshade-mpi`), so a flag means the same everywhere. Every value
//! is range-checked here or in the core's check pass, and every error is one
//! line naming the flag.

use clap::{Args, ValueEnum};
use std::path::PathBuf;
use volshade_core::render::Reduction;
use volshade_core::GradientEstimator;

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum RawType {
    U8,
    I16,
    U16,
    F32,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Endian {
    Little,
    Big,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Orient {
    /// Turn oriented scans so that rotation 0 is an upright frontal view.
    Auto,
    /// Use the volume's index axes as they are stored.
    None,
}

/// How a file is read: raw layout, time point, window, orientation.
#[derive(Args, Debug, Clone)]
pub struct FileArgs {
    /// Time point of a 4-D volume, from 0.
    #[arg(long, value_name = "T", default_value_t = 0)]
    pub time: usize,
    /// Window mapped onto grey values 0..=255: LO:HI in the file's physical
    /// units, `auto` (the 0.5-99.5th percentiles, 8-bit scans too), or a CT
    /// preset: bone (300:1500), skin (-200:200), soft (-160:240).
    #[arg(long, value_name = "LO:HI|PRESET", value_parser = parse_window, allow_hyphen_values = true, default_value = "auto")]
    pub window: volshade_formats::Window,
    /// Orientation of scans that state one.
    #[arg(long, value_enum, default_value = "auto")]
    pub orient: Orient,
    /// The window a CT preset assumes (`--preset`), set by the front end
    /// from the rendering flags: used instead of `auto` for a file in
    /// Hounsfield units.
    #[arg(skip)]
    pub preset_window: Option<[f64; 2]>,
    /// The orientation of a file that states none, as the three directions its stored axes increase toward: RAS, LPS, LAS, … (default: NRRD, MetaImage and DICOM as LPS, as ITK and 3D Slicer read them; NIfTI, raw and .den as RAS).
    #[arg(long, value_name = "CODE", value_parser = parse_axis_code, conflicts_with = "orient")]
    pub assume_orientation: Option<volshade_formats::patient_frame::AxisCode>,
    /// Read INPUT as raw samples of these dimensions.
    #[arg(long, value_name = "X,Y,Z", value_parser = parse_dims)]
    pub raw_dims: Option<[usize; 3]>,
    /// Raw sample type.
    #[arg(long, value_enum, default_value = "u8", requires = "raw_dims")]
    pub raw_type: RawType,
    /// Raw byte order.
    #[arg(long, value_enum, default_value = "little", requires = "raw_dims")]
    pub raw_endian: Endian,
    /// Bytes to skip before the raw samples.
    #[arg(long, value_name = "BYTES", default_value_t = 0, requires = "raw_dims")]
    pub raw_skip: u64,
    /// Raw voxel spacing in mm, each 1e-6..=1e6.
    #[arg(long, value_name = "X,Y,Z", value_parser = parse_spacing, default_value = "1,1,1", requires = "raw_dims")]
    pub raw_spacing: [f64; 3],
    /// Most bytes of samples a file may declare or inflate to (all time
    /// points), checked before anything is allocated; 1..=1099511627776.
    #[arg(long, value_name = "BYTES", default_value_t = 8 << 30, value_parser = clap::value_parser!(u64).range(1..=1 << 40))]
    pub max_input_bytes: u64,
    /// Which series of a DICOM directory that holds several: its number as
    /// listed (1, 2, ...) or its SeriesInstanceUID.
    #[arg(long, value_name = "N|UID", value_parser = parse_series)]
    pub series: Option<volshade_formats::SeriesChoice>,
    /// Level of an OME-Zarr pyramid, 0 (the finest) and up. Default: the
    /// coarsest whose voxels are no larger than an output pixel.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(0..=64))]
    pub level: Option<u32>,
}

pub fn parse_estimator(s: &str) -> Result<GradientEstimator, String> {
    GradientEstimator::parse(s).map_err(|e| e.to_string())
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum IntegrationArg {
    /// Segments between resampled grey values, through pre-integrated tables.
    PreIntegrated,
    /// Voxels classified before resampling (VolPack's).
    PreClassified,
}

impl From<IntegrationArg> for volshade_core::render::Integration {
    fn from(s: IntegrationArg) -> Self {
        match s {
            IntegrationArg::PreIntegrated => Self::PreIntegrated,
            IntegrationArg::PreClassified => Self::PreClassified,
        }
    }
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum SurfaceArg {
    /// Surfaces between the voxels at the output's resolution.
    SubVoxel,
    /// The paper's voxel surfaces.
    Voxel,
}

impl From<SurfaceArg> for volshade_core::render::SurfaceDetail {
    fn from(s: SurfaceArg) -> Self {
        match s {
            SurfaceArg::SubVoxel => Self::SubVoxel,
            SurfaceArg::Voxel => Self::Voxel,
        }
    }
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Index {
    /// The paper's index: the most significant bits of each component.
    Msb,
    /// Block floating point: a shared shift by the largest component's leading zeros first.
    BlockFloat,
    /// Cube map: the largest component's face and the two others over it (a divider; not in the hardware model).
    Cube,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Specular {
    /// (R·V)^n, R the reflected light direction.
    Phong,
    /// (N·H)^n, H the halfway vector.
    Blinn,
}

/// Where the input volume and the thread count come from.
#[derive(Args, Debug, Clone)]
pub struct InputArgs {
    /// A volume file (.nii, .nii.gz, .nrrd, .nhdr, .mhd, .mha, .den, .dcm),
    /// a DICOM directory, raw samples with --raw-dims, or a generated volume
    /// (sphere, ellipsoid, box, cylinder, torus, with optional parameters:
    /// `sphere:size=64,radius=24,supersample=16`). Default: the paper's sphere.
    pub input: Option<String>,
    #[command(flatten)]
    pub file: FileArgs,
    /// Threads (processing elements), 1..=256; the output does not depend on it.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=256))]
    pub threads: Option<u32>,
}

impl InputArgs {
    pub fn threads(&self) -> usize {
        self.threads
            .map(|t| t as usize)
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
    }
}

#[derive(Args, Debug)]
pub struct RenderArgs {
    /// Output PNG file, or - for standard output.
    #[arg(short, long, value_name = "FILE.png", help_heading = "Output")]
    pub output: PathBuf,
    /// Print one line of JSON: image size, pixels covered, milliseconds per stage.
    #[arg(long, help_heading = "Output")]
    pub json: bool,
    #[command(flatten, next_help_heading = "Input")]
    pub input: InputArgs,
    #[command(flatten)]
    pub flags: RenderFlags,
}

/// Every flag that shapes a rendering: shared by `render`, `animate` and `view`.
#[derive(Args, Debug, Clone)]
pub struct RenderFlags {
    /// Gradient estimator: central, cubic (prewitt), sobel, scharr, zucker-hummel, weights:A,E,C (3×3×3 side weights on the axis, edges and corners, each 0..=255), binomial5, farid5 or gaussian5[:SIGMA] (5×5×5, SIGMA 0.5..=2).
    #[arg(help_heading = "Shading", long, value_name = "NAME", value_parser = parse_estimator, default_value = "farid5")]
    pub estimator: GradientEstimator,
    /// Shading table size in index bits (9, 12, 15, 18, 21, 24), or `off` for
    /// double precision with no table.
    #[arg(help_heading = "Shading", long, value_parser = parse_lut, default_value = "21", conflicts_with = "lut_bits")]
    pub lut: Option<u32>,
    /// Shading table bits per gradient component, 3..=8 (instead of --lut).
    #[arg(help_heading = "Shading", long, value_parser = clap::value_parser!(u32).range(3..=8))]
    pub lut_bits: Option<u32>,
    /// Surfaces: sub-voxel (each output pixel's ray meets the interpolated surface; anti-aliased silhouettes) or voxel (the paper's: each visible voxel's shade, magnified; what hwsim and the RTL compute). Cut-aways, axis lights, exact normals and threshold 0 draw voxel surfaces.
    #[arg(
        help_heading = "Shading",
        long,
        value_enum,
        default_value = "sub-voxel"
    )]
    pub surface: SurfaceArg,
    /// Table index: the paper's most significant bits, block floating point (both as the hardware builds them), or the cube map (the default: the finest at any size).
    #[arg(help_heading = "Shading", long, value_enum, default_value = "cube")]
    pub index: Index,
    /// Shade with the generated solid's exact normals (the paper's Figure 10) instead of gradients.
    #[arg(help_heading = "Shading", long)]
    pub exact_normals: bool,
    /// Voxels with grey value >= T are opaque, 0..=255, or `auto`: 128 for
    /// generated volumes, Otsu's threshold of the windowed grey values for files.
    #[arg(help_heading = "Shading", long, value_name = "T|auto", value_parser = parse_threshold, allow_negative_numbers = true, default_value = "auto")]
    pub threshold: Threshold,
    /// Degrees about the volume's x, then y, then z axis (+X: the top toward
    /// the viewer; +Y: the right side toward the viewer; +Z: clockwise).
    #[arg(help_heading = "View", long, value_name = "X,Y,Z", value_parser = parse_triple, allow_hyphen_values = true, default_value = "0,0,0")]
    pub rotate: [f64; 3],
    /// A named view instead of --rotate: anterior, posterior, left, right,
    /// superior, inferior, anterior-left, anterior-right, posterior-left,
    /// posterior-right, superior-anterior, inferior-anterior (in the
    /// patient's terms for an oriented scan; see the README for the angles).
    #[arg(help_heading = "View", long, value_name = "NAME", value_parser = parse_view, conflicts_with = "rotate")]
    pub view: Option<[f64; 3]>,
    /// Pixels per voxel (of the finest spacing), 0.01..=64. Default: fit
    /// the framed region (--framing) into 90 % of the image.
    #[arg(help_heading = "View", long, value_name = "F", allow_negative_numbers = true, value_parser = parse_zoom)]
    pub zoom: Option<f64>,
    /// What the view centres on and fits: `opaque`, the box of the opaque
    /// voxels; `volume`, the whole grid; or X0,Y0,Z0,X1,Y1,Z1, a box of
    /// stored voxel indices (as the viewer's screenshots name it).
    #[arg(help_heading = "View", long, value_name = "opaque|volume|X0,Y0,Z0,X1,Y1,Z1", value_parser = parse_framing, allow_hyphen_values = true, default_value = "opaque")]
    pub framing: FramingArg,
    /// How the framed box sets the scale without --zoom: `this-view`, its
    /// projection at this view into 90 % of the image (render's default),
    /// or `every-view`, its diagonal into 90 % of the smaller edge, the same
    /// at any rotation (animate's and view's default: no pulsing as it turns).
    #[arg(help_heading = "View", long, value_enum)]
    pub fit: Option<FitArg>,
    /// Move the picture X pixels right and Y pixels down, each within ±65536.
    #[arg(help_heading = "View", long, value_name = "X,Y", value_parser = parse_pan, allow_hyphen_values = true, default_value = "0,0")]
    pub pan: [f64; 2],
    /// Image size in pixels, each edge 1..=16384.
    #[arg(help_heading = "View", long, value_name = "WxH", value_parser = parse_size, default_value = "512x512")]
    pub size: [usize; 2],
    /// Direction toward the light: X,Y,Z in the patient's RAS frame (x
    /// toward the patient's right, y anterior, z superior; a file without
    /// an orientation, or --orient none, has its stored axes), a name
    /// (anterior, left, superior-left, …), or view:X,Y,Z in the picture's
    /// terms (x right, y up, z toward the viewer), which turns with the
    /// view. Default: from the viewer's upper left, view:-0.4,0.5,1.
    #[arg(help_heading = "Shading", long, value_name = "X,Y,Z|NAME|view:X,Y,Z", value_parser = parse_light, allow_hyphen_values = true)]
    pub light: Option<LightArg>,
    /// Ambient term ka·Ia, 0..=1.
    #[arg(help_heading = "Shading", long, value_name = "A", allow_negative_numbers = true, value_parser = parse_unit, default_value_t = 0.1)]
    pub ambient: f64,
    /// Diffuse term kd·Ip, 0..=1.
    #[arg(help_heading = "Shading", long, value_name = "D", allow_negative_numbers = true, value_parser = parse_unit, default_value_t = 0.75)]
    pub diffuse: f64,
    /// Specular term ks·Ip, 0..=1.
    #[arg(help_heading = "Shading", long, value_name = "S", allow_negative_numbers = true, value_parser = parse_unit, default_value_t = 0.25)]
    pub specular: f64,
    /// Specular exponent n, 1..=1000.
    #[arg(help_heading = "Shading", long, value_name = "N", allow_negative_numbers = true, value_parser = parse_shininess, default_value_t = 24.0)]
    pub shininess: f64,
    /// Specular model.
    #[arg(help_heading = "Shading", long, value_enum, default_value = "blinn")]
    pub specular_model: Specular,
    /// Lights at infinity on the stored axes, instead of --light: any of
    /// +x,-x,+y,-y,+z,-z, or anterior, posterior, left, right, superior,
    /// inferior (each on the stored axis nearest that direction). Diffuse
    /// only; several are normalised so that their sum never saturates
    /// (each gives diffuse/√m, m the number of axes lit).
    #[arg(
        help_heading = "Lights and cut-aways",
        long,
        value_name = "LIST",
        allow_hyphen_values = true
    )]
    pub axis_lights: Option<String>,
    /// Axis lights cast shadows, computed as the volume streams.
    #[arg(help_heading = "Lights and cut-aways", long, requires = "axis_lights")]
    pub shadows: bool,
    /// Make a region transparent: box:X0,Y0,Z0,X1,Y1,Z1 or halfspace:A,B,C,D (removes A·x+B·y+C·z > D), in --cut-units; up to 4.
    #[arg(
        help_heading = "Lights and cut-aways",
        long,
        value_name = "SPEC",
        allow_hyphen_values = true
    )]
    pub cut: Vec<String>,
    /// Units of --cut: `voxels` (stored voxel indices) or `mm` (the
    /// patient's RAS frame, as `info` prints the extent; a box needs a scan
    /// whose axes lie along the patient's).
    #[arg(
        help_heading = "Lights and cut-aways",
        long,
        value_enum,
        default_value = "voxels"
    )]
    pub cut_units: CutUnits,
    /// What cut faces show: the original grey data, or the shaded surface.
    #[arg(
        help_heading = "Lights and cut-aways",
        long,
        value_enum,
        default_value = "grey"
    )]
    pub cut_shows: CutShowsArg,
    /// Cut-face voxels below this grey value stay transparent, 0..=255.
    #[arg(
        help_heading = "Lights and cut-aways",
        long,
        value_name = "G",
        default_value_t = 1
    )]
    pub cut_floor: u8,
    /// Vector instructions for this frame: scalar, sse2, avx2, avx512 (at
    /// most what this CPU runs); default: the best it runs, capped by
    /// VOLSHADE_CPU. The image does not depend on it.
    #[arg(help_heading = "Shading", long, value_enum)]
    pub cpu: Option<CpuArg>,
    /// Planes inserted along the coarsest axis of a thick-slice scan (when
    /// its spacing is over 1.5 × the finest: the scan is then drawn at its
    /// in-plane resolution): `linear`, `cubic` (Catmull–Rom over four
    /// slices) or `none` (the stored grid).
    #[arg(help_heading = "View", long, value_enum, default_value = "linear")]
    pub interpolate: InterpolateArg,
    #[command(flatten, next_help_heading = "Blend")]
    pub blend: BlendFlags,
}

/// The blend and its transfer function: shared by render, animate, view and bench.
#[derive(Args, Debug, Clone)]
pub struct BlendFlags {
    /// How the voxels along a ray become a pixel: `surface` (the first
    /// voxel at or above the threshold, shaded: the paper's), `composite`
    /// (front-to-back "over" through --opacity and --colour, shaded), or a
    /// projection through --colour: `mip`, `minip` or `average` (largest,
    /// smallest or mean grey value). Default: surface, or composite with
    /// --preset.
    #[arg(long, value_name = "BLEND", value_parser = parse_blend)]
    pub blend: Option<BlendArg>,
    /// Opacity by windowed grey value for composite: V:A,... (V 0..=255, A
    /// 0..=1, the opacity of a 1 mm layer), piecewise linear. Default
    /// 64:0,255:0.5, or the preset's.
    #[arg(long, value_name = "V:A,...")]
    pub opacity: Option<String>,
    /// Colour by windowed grey value: grey, bone, hot, viridis, or
    /// V:#RRGGBB,... stops (linear in sRGB between them). Default: grey, or
    /// the preset's. A map that is not grey writes an RGB image.
    #[arg(long, alias = "color", value_name = "NAME|V:#RRGGBB,...")]
    pub colour: Option<String>,
    /// Opacity factor by gradient magnitude (grey levels per mm) for
    /// composite: G:F,... (F 0..=1): boundaries inside translucent tissue.
    #[arg(long, value_name = "G:F,...")]
    pub opacity_gradient: Option<String>,
    /// A named transfer function for composite: ct-bone, ct-skin-over-bone,
    /// ct-angio, mr-brain (see the README for each one's window).
    #[arg(long, value_name = "NAME")]
    pub preset: Option<String>,
    /// A composited pixel takes no more samples once its opacity reaches
    /// this, 0.5..=1 (1: never).
    #[arg(long, value_name = "A", value_parser = parse_termination, default_value_t = 0.99)]
    pub termination: f32,
    /// Where composite applies the transfer function: pre-integrated (the
    /// grey values resampled onto the rays and each segment between two
    /// samples classified whole: no slice bands on steep ramps) or
    /// pre-classified (each voxel classified, then its colour resampled:
    /// VolPack's). Cut-aways composite pre-classified.
    #[arg(long, value_enum, default_value = "pre-integrated")]
    pub integration: IntegrationArg,
    /// MIP's depth cue, 0..=1: each sample's value scaled by 1 − D·t, t from
    /// 0 at the nearest plane to 1 at the farthest (0: plain MIP).
    #[arg(long, value_name = "D", value_parser = parse_depth_cue, default_value_t = 0.0)]
    pub depth_cue: f32,
    /// What shows through a translucent frame: #RRGGBB or a grey value 0..=255.
    #[arg(long, value_name = "#RRGGBB|G", value_parser = parse_background, default_value = "0")]
    pub background: [u8; 3],
}

/// A `--blend` name: surface, composite, or an intensity projection by
/// its reduction's name (the list is the core's, [`Reduction::ALL`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BlendArg {
    Surface,
    Composite,
    Projection(Reduction),
}

impl BlendArg {
    pub fn name(self) -> &'static str {
        match self {
            BlendArg::Surface => "surface",
            BlendArg::Composite => "composite",
            BlendArg::Projection(r) => r.name(),
        }
    }
}

pub fn parse_blend(s: &str) -> Result<BlendArg, String> {
    match s {
        "surface" => Ok(BlendArg::Surface),
        "composite" => Ok(BlendArg::Composite),
        _ => Reduction::from_name(s)
            .map(BlendArg::Projection)
            .ok_or_else(|| {
                let names: Vec<&str> = ["surface", "composite"]
                    .into_iter()
                    .chain(Reduction::ALL.iter().map(|r| r.name()))
                    .collect();
                format!("expected one of {}", names.join(", "))
            }),
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FramingArg {
    Opaque,
    Volume,
    Box([[f64; 3]; 2]),
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum FitArg {
    ThisView,
    EveryView,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum CutUnits {
    Voxels,
    Mm,
}

/// A `--light` direction, unit length.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LightArg {
    /// In the patient's RAS frame (or the stored axes).
    Patient([f64; 3]),
    /// In the renderer's view frame (x right, y down, depth away).
    View([f64; 3]),
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum InterpolateArg {
    None,
    Linear,
    Cubic,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum CpuArg {
    Scalar,
    Sse2,
    Avx2,
    Avx512,
}

impl From<CpuArg> for volshade_core::simd::CpuLevel {
    fn from(c: CpuArg) -> Self {
        use volshade_core::simd::CpuLevel;
        match c {
            CpuArg::Scalar => CpuLevel::Scalar,
            CpuArg::Sse2 => CpuLevel::Sse2,
            CpuArg::Avx2 => CpuLevel::Avx2,
            CpuArg::Avx512 => CpuLevel::Avx512,
        }
    }
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum CutShowsArg {
    /// The original scan, unshaded (the paper's Figure 9).
    Grey,
    /// The shaded surface of the cut volume.
    Surface,
}

/// Collapse clap's multi-line error into one line.
pub fn one_line(rendered: &str) -> String {
    let parts: Vec<&str> = rendered
        .lines()
        .map(str::trim)
        .filter(|l| {
            !l.is_empty() && !l.starts_with("For more information") && !l.starts_with("Usage:")
        })
        .collect();
    // A line ending in ':' introduces the next ("not provided: --output").
    let mut line = String::new();
    for part in parts.iter().map(|p| quote_shortened(p)) {
        if !line.is_empty() {
            line.push_str(if line.ends_with(':') { " " } else { "; " });
        }
        line.push_str(&part);
    }
    line
}

/// clap's "invalid value 'VALUE' for '--flag'" with VALUE cut to 80
/// characters: a refusal never echoes a long argument whole.
fn quote_shortened(line: &str) -> String {
    const OPEN: &str = "invalid value '";
    let Some(start) = line.find(OPEN).map(|i| i + OPEN.len()) else {
        return line.to_string();
    };
    let Some(length) = line[start..].rfind("' for '") else {
        return line.to_string();
    };
    let value = &line[start..start + length];
    match value.char_indices().nth(80) {
        None => line.to_string(),
        Some((cut, _)) => format!(
            "{}{}…{}",
            &line[..start],
            &value[..cut],
            &line[start + length..]
        ),
    }
}

pub fn parse_axis_code(s: &str) -> Result<volshade_formats::patient_frame::AxisCode, String> {
    volshade_formats::patient_frame::AxisCode::parse(s)
}

pub fn parse_window(s: &str) -> Result<volshade_formats::Window, String> {
    volshade_formats::Window::parse(s)
}

pub fn parse_dims(s: &str) -> Result<[usize; 3], String> {
    const WHAT: &str = "three whole numbers X,Y,Z, each 1..=65535";
    let v: Vec<usize> = s
        .split(',')
        .map(|t| t.trim().parse::<usize>())
        .collect::<Result<_, _>>()
        .map_err(|_| WHAT.to_string())?;
    let d: [usize; 3] = v.try_into().map_err(|_| WHAT.to_string())?;
    if d.iter().any(|&x| !(1..=65535).contains(&x)) {
        return Err(WHAT.into());
    }
    Ok(d)
}

pub fn parse_spacing(s: &str) -> Result<[f64; 3], String> {
    const WHAT: &str = "three spacings X,Y,Z in mm, each 1e-6..=1e6";
    let v = parse_numbers::<3>(s, WHAT)?;
    if v.iter()
        .any(|x| !volshade_core::volume::SPACING_RANGE.contains(x))
    {
        return Err(format!("expected {WHAT}"));
    }
    Ok(v)
}

pub fn parse_series(s: &str) -> Result<volshade_formats::SeriesChoice, String> {
    volshade_formats::SeriesChoice::parse(s)
}

/// An opacity threshold, or `auto` (None).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Threshold(pub Option<u8>);

pub fn parse_threshold(s: &str) -> Result<Threshold, String> {
    if s == "auto" {
        return Ok(Threshold(None));
    }
    s.parse::<u8>()
        .map(|t| Threshold(Some(t)))
        .map_err(|_| "expected an integer in 0..=255 or auto".to_string())
}

/// The named views and the `--rotate` angles they stand for.
pub const VIEWS: [(&str, [f64; 3]); 12] = [
    ("anterior", [0.0, 0.0, 0.0]),
    ("posterior", [0.0, 180.0, 0.0]),
    ("left", [0.0, 90.0, 0.0]),
    ("right", [0.0, -90.0, 0.0]),
    ("superior", [90.0, 0.0, 180.0]),
    ("inferior", [-90.0, 0.0, 0.0]),
    ("anterior-left", [0.0, 45.0, 0.0]),
    ("anterior-right", [0.0, -45.0, 0.0]),
    ("posterior-left", [0.0, 135.0, 0.0]),
    ("posterior-right", [0.0, -135.0, 0.0]),
    ("superior-anterior", [45.0, 0.0, 0.0]),
    ("inferior-anterior", [-45.0, 0.0, 0.0]),
];

pub fn parse_view(s: &str) -> Result<[f64; 3], String> {
    VIEWS
        .iter()
        .find(|(name, _)| *name == s)
        .map(|(_, r)| *r)
        .ok_or_else(|| {
            let names: Vec<&str> = VIEWS.iter().map(|(n, _)| *n).collect();
            format!("expected one of {}", names.join(", "))
        })
}

pub fn parse_lut(s: &str) -> Result<u32, String> {
    const RANGE: &str = "9, 12, 15, 18, 21, 24 (index bits) or off";
    if s == "off" {
        return Ok(0);
    }
    match s.parse::<u32>() {
        Ok(bits) if bits % 3 == 0 && (9..=24).contains(&bits) => Ok(bits),
        _ => Err(format!("expected {RANGE}")),
    }
}

pub fn parse_numbers<const N: usize>(s: &str, what: &str) -> Result<[f64; N], String> {
    let values: Vec<f64> = s
        .split(',')
        .map(|t| t.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("expected {what}"))?;
    let array: [f64; N] = values.try_into().map_err(|_| format!("expected {what}"))?;
    if array.iter().any(|v| !v.is_finite()) {
        return Err(format!("expected finite numbers {what}"));
    }
    Ok(array)
}

pub fn parse_triple(s: &str) -> Result<[f64; 3], String> {
    parse_numbers::<3>(s, "three numbers X,Y,Z")
}

/// A direction: three finite numbers, not all zero, returned as a unit
/// vector (scaled by the largest first, so 1e308,1e308,1e308 is (1,1,1)/√3).
pub fn parse_direction(s: &str) -> Result<[f64; 3], String> {
    const WHAT: &str = "three finite numbers X,Y,Z, not all zero";
    let v = parse_numbers::<3>(s, WHAT)?;
    volshade_core::lighting::unit(v, "direction").map_err(|_| format!("expected {WHAT}"))
}

pub fn parse_light(s: &str) -> Result<LightArg, String> {
    const WHAT: &str = "X,Y,Z (not all zero), a direction name (anterior, posterior, left, right, superior, inferior, or several joined by -), or view:X,Y,Z";
    if let Some(rest) = s.strip_prefix("view:") {
        parse_direction(rest).map_err(|_| format!("expected {WHAT}"))?;
        // As given (the pipeline normalises it), so a viewer screenshot's
        // light reads back to the same bits. The user's up and toward the
        // viewer are the renderer's -y and -depth.
        let [x, y, z] = parse_numbers::<3>(rest, WHAT)?;
        return Ok(LightArg::View([x, -y, -z]));
    }
    if s.starts_with(|c: char| c.is_ascii_alphabetic()) {
        return volshade_formats::patient_frame::named_direction(s)
            .map(LightArg::Patient)
            .ok_or_else(|| format!("expected {WHAT}"));
    }
    parse_direction(s)
        .map(LightArg::Patient)
        .map_err(|_| format!("expected {WHAT}"))
}

pub fn parse_framing(s: &str) -> Result<FramingArg, String> {
    const WHAT: &str =
        "opaque, volume, or a box X0,Y0,Z0,X1,Y1,Z1 of voxel indices with X0 <= X1, Y0 <= Y1, Z0 <= Z1";
    match s {
        "opaque" => return Ok(FramingArg::Opaque),
        "volume" => return Ok(FramingArg::Volume),
        _ => {}
    }
    let v = parse_numbers::<6>(s, WHAT)?;
    let (low, high) = ([v[0], v[1], v[2]], [v[3], v[4], v[5]]);
    if (0..3).any(|k| low[k] > high[k]) {
        return Err(format!("expected {WHAT}"));
    }
    Ok(FramingArg::Box([low, high]))
}

pub fn parse_depth_cue(s: &str) -> Result<f32, String> {
    parse_in_range(s, 0.0, 1.0, "0..=1").map(|v| v as f32)
}

pub fn parse_termination(s: &str) -> Result<f32, String> {
    parse_in_range(s, 0.5, 1.0, "0.5..=1").map(|v| v as f32)
}

pub fn parse_background(s: &str) -> Result<[u8; 3], String> {
    const WHAT: &str = "#RRGGBB or a grey value 0..=255";
    if let Some(hex) = s.strip_prefix('#') {
        return volshade_core::transfer_function::hex_rgb(hex)
            .ok_or_else(|| format!("expected {WHAT}"));
    }
    s.trim()
        .parse::<u8>()
        .map(|g| [g; 3])
        .map_err(|_| format!("expected {WHAT}"))
}

pub fn parse_pan(s: &str) -> Result<[f64; 2], String> {
    const WHAT: &str = "X,Y pixels, each within ±65536";
    let v = parse_numbers::<2>(s, WHAT)?;
    if v.iter().any(|p| p.abs() > 65536.0) {
        return Err(format!("expected {WHAT}"));
    }
    Ok(v)
}

pub fn parse_in_range(s: &str, low: f64, high: f64, range: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && (low..=high).contains(&v) => Ok(v),
        _ => Err(format!("expected a number in {range}")),
    }
}

pub fn parse_unit(s: &str) -> Result<f64, String> {
    parse_in_range(s, 0.0, 1.0, "0..=1")
}

pub fn parse_shininess(s: &str) -> Result<f64, String> {
    parse_in_range(s, 1.0, 1000.0, "1..=1000")
}

pub fn parse_zoom(s: &str) -> Result<f64, String> {
    parse_in_range(s, 0.01, 64.0, "0.01..=64")
}

pub fn parse_size(s: &str) -> Result<[usize; 2], String> {
    const WHAT: &str = "WxH with each edge in 1..=16384";
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("expected {WHAT}"))?;
    let edge = |t: &str| match t.trim().parse::<usize>() {
        Ok(v) if (1..=16384).contains(&v) => Ok(v),
        _ => Err(format!("expected {WHAT}")),
    };
    Ok([edge(w)?, edge(h)?])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn value_parsers_accept_the_documented_forms() {
        assert_eq!(parse_lut("off"), Ok(0));
        assert_eq!(parse_lut("15"), Ok(15));
        assert!(parse_lut("16").is_err() && parse_lut("27").is_err() && parse_lut("6").is_err());
        assert_eq!(parse_triple("10,-20.5, 3"), Ok([10.0, -20.5, 3.0]));
        assert!(parse_triple("1,2").is_err() && parse_triple("1,2,nan").is_err());
        assert!(parse_direction("0,0,0").is_err());
        assert_eq!(parse_light("0,0,2"), Ok(LightArg::Patient([0.0, 0.0, 1.0])));
        assert_eq!(
            parse_light("anterior"),
            Ok(LightArg::Patient([0.0, 1.0, 0.0]))
        );
        assert_eq!(
            parse_light("view:0,2,0"),
            Ok(LightArg::View([0.0, -2.0, 0.0]))
        );
        assert!(parse_light("sideways").is_err() && parse_light("view:0,0,0").is_err());
        assert_eq!(parse_pan("-3,4.5"), Ok([-3.0, 4.5]));
        assert_eq!(parse_background("#ff8000"), Ok([255, 128, 0]));
        assert_eq!(parse_background("30"), Ok([30; 3]));
        assert!(parse_background("#ff80").is_err() && parse_background("300").is_err());
        assert!(parse_termination("0.4").is_err() && parse_termination("1").is_ok());
        assert_eq!(parse_framing("opaque"), Ok(FramingArg::Opaque));
        assert_eq!(
            parse_framing("1,2,3,4,5,6"),
            Ok(FramingArg::Box([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]))
        );
        assert!(parse_framing("4,2,3,1,5,6").is_err() && parse_framing("box").is_err());
        assert!(parse_pan("1e9,0").is_err() && parse_pan("1").is_err());
        // Issue 13 (12): huge but finite directions are directions.
        let d = parse_direction("1e308,1e308,1e308").unwrap();
        assert!(
            d.iter().all(|c| (c - 1.0 / 3f64.sqrt()).abs() < 1e-12),
            "{d:?}"
        );
        assert!(parse_spacing("1e-200,1,1").is_err() && parse_spacing("1,1e300,1").is_err());
        assert_eq!(parse_size("640x480"), Ok([640, 480]));
        assert!(
            parse_size("0x10").is_err()
                && parse_size("20000x10").is_err()
                && parse_size("10").is_err()
        );
        assert!(
            parse_unit("1.01").is_err()
                && parse_zoom("0").is_err()
                && parse_shininess("0.5").is_err()
        );
    }
}

/// How much of a volume is held at once: `render`, `animate` and `bench`.
#[derive(Args, Debug, Clone, Copy, Default)]
pub struct MemoryArgs {
    /// Most bytes of a volume's voxels to hold at once (its samples, grey
    /// values, inserted planes and a composite's runs), 2^20..=2^44. A volume
    /// over it renders straight from its file, one slab of planes at a time
    /// (raw, .nii, NRRD/MetaImage with raw samples, or a generated volume):
    /// voxel surfaces, MIP, MinIP and pre-classified composites.
    #[arg(long, value_name = "BYTES", help_heading = "Memory", value_parser = clap::value_parser!(u64).range(1 << 20..=1 << 44))]
    pub memory_limit: Option<u64>,
    /// Render from the file one slab of planes at a time, in N slabs
    /// (1..=65535, at most one per plane), whatever its size.
    #[arg(long, value_name = "N", help_heading = "Memory", value_parser = clap::value_parser!(u32).range(1..=65535))]
    pub slabs: Option<u32>,
}
