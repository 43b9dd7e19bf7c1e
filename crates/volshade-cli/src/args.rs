//! The `volshade` program's commands and their arguments. The flags of a
//! rendering are `volshade_settings::flags`, shared with the other front
//! ends.

use clap::{Args, Parser, Subcommand, ValueEnum};
use std::path::PathBuf;
use volshade_core::GradientEstimator;
pub use volshade_settings::flags::*;

#[derive(Parser, Debug)]
#[command(
    name = "volshade",
    version,
    about = "Video-rate smooth shading of volume data (Doggett & Hellestrand)"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
    /// An output that is a symbolic link: write the regular file it leads
    /// to (the link stays). Without it a link is refused, as are devices,
    /// FIFOs, directories and the inputs themselves.
    #[arg(long, global = true)]
    pub follow_symlinks: bool,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Render a volume to a PNG (grey, or RGB through a colour map).
    Render(RenderCommand),
    /// Write the integer gradient of every voxel as a NIfTI-1 vector image.
    Gradient(GradientArgs),
    /// Describe a volume: dimensions, type, spacing, value range, orientation, time points.
    Info(InfoArgs),
    /// Convert a volume to NIfTI, NRRD, MetaImage, VolPack .den or raw.
    Convert(ConvertArgs),
    /// Run the cycle-accurate hardware model and check it against the library.
    Hwsim(HwsimArgs),
    /// Write an animation (APNG, GIF, or MP4 with ffmpeg): a turntable, or the time points of a 4-D volume.
    Animate(AnimateArgs),
    /// Open a window on a volume: drag to rotate, wheel to zoom, keys for everything else (h: help).
    View(ViewArgs),
    /// Serve a page for the browser (token in the printed URL): drag to rotate, wheel to zoom, shift-drag to pan, a transfer-function editor; frames rendered here.
    Serve(ServeArgs),
    /// Time the pipeline: ms per frame, frames per second and ns per voxel, with 1 thread and with all.
    Bench(BenchArgs),
    /// Reproduce the paper's results: `sphere` (Table 1, Figures 6 and 10) or `normals` (angular accuracy).
    #[command(subcommand)]
    Experiment(Experiment),
}

/// `volshade render`: render's flags, and how much of the volume to hold.
#[derive(Args, Debug)]
pub struct RenderCommand {
    #[command(flatten)]
    pub render: RenderArgs,
    #[command(flatten)]
    pub memory: MemoryArgs,
}

/// `volshade serve [INPUT] [render's flags] [--port P] [--bind ADDR] [--threads N]`.
#[derive(Args, Debug)]
pub struct ServeArgs {
    /// INPUT (a file or a generated volume; default: a sphere), render's flags
    /// (the page's frames start from them), and: `--port P` (default 8765;
    /// 0: any free port), `--bind ADDR` (default 127.0.0.1: this machine
    /// only), `--threads N`.
    #[arg(
        trailing_var_arg = true,
        allow_hyphen_values = true,
        value_name = "ARGS"
    )]
    pub words: Vec<String>,
}

#[derive(Args, Debug)]
pub struct BenchArgs {
    /// A volume to time (file or generated); default: the built-in spheres of 64³, 128³ and 256³.
    pub input: Option<String>,
    #[command(flatten)]
    pub file: FileArgs,
    /// Frames timed per row (each from a new view), 1..=1000; the median is reported.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=1000), default_value_t = 9)]
    pub frames: u32,
    /// Image size in pixels.
    #[arg(long, value_name = "WxH", value_parser = parse_size, default_value = "512x512")]
    pub size: [usize; 2],
    /// Pixels per voxel of the finest spacing (default: each view fitted).
    #[arg(long, value_name = "Z", value_parser = parse_zoom)]
    pub zoom: Option<f64>,
    /// Shading table index bits (9..24 by 3) or off.
    #[arg(long, value_parser = parse_lut, default_value = "15")]
    pub lut: u32,
    /// Which modes to time: streaming (a new volume every frame), static (precomputed once), or both.
    #[arg(long, value_enum, default_value = "both")]
    pub mode: BenchMode,
    /// Voxels with grey value >= T are opaque, 0..=255, or auto (128 for generated volumes, Otsu for files).
    #[arg(long, value_name = "T|auto", value_parser = parse_threshold, default_value = "auto")]
    pub threshold: Threshold,
    /// Gradient estimator: central, cubic (prewitt), sobel, scharr, zucker-hummel, weights:A,E,C (3×3×3 side weights on the axis, edges and corners, each 0..=255), binomial5, farid5 or gaussian5[:SIGMA] (5×5×5, SIGMA 0.5..=2).
    #[arg(long, value_name = "NAME", value_parser = parse_estimator, default_value = "farid5")]
    pub estimator: GradientEstimator,
    /// Also time the paper's order (every opaque voxel shaded as it streams) as a baseline row.
    #[arg(long)]
    pub paper_order: bool,
    /// Also time streaming with three shadowed axis lights (+x, -y, -z) and a corner cut-away (the lit path).
    #[arg(long)]
    pub lit: bool,
    /// A blend other than surface times its streaming and static modes
    /// (static: `TranslucentVolume` for composite; projections stream).
    #[command(flatten)]
    pub blend: BlendFlags,
    /// Render straight from the file, one slab at a time: rows of a
    /// sequential read of the file, of the slabs read, and of frames.
    #[command(flatten)]
    pub memory: MemoryArgs,
    /// Print a JSON array of rows.
    #[arg(long)]
    pub json: bool,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum BenchMode {
    Streaming,
    Static,
    Both,
}

#[derive(Args, Debug)]
pub struct AnimateArgs {
    #[command(flatten)]
    pub input: InputArgs,
    /// Output: .png or .apng (animated PNG), .gif, or .mp4 (needs ffmpeg on PATH); - writes APNG to standard output.
    #[arg(short, long, value_name = "FILE")]
    pub output: PathBuf,
    /// Turn the volume this many degrees about the vertical axis over the
    /// animation (-3600..=3600; 360 loops seamlessly: the last frame stops one step short).
    #[arg(long, value_name = "DEGREES", allow_negative_numbers = true, value_parser = parse_turntable)]
    pub turntable: Option<f64>,
    /// Frames, 1..=3600. Default: 36 for a turntable; the time points from --time to the last for a 4-D volume.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=3600))]
    pub frames: Option<u32>,
    /// Frames per second of the animation, 1..=100.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=100), default_value_t = 25)]
    pub fps: u32,
    #[command(flatten)]
    pub memory: MemoryArgs,
    #[command(flatten)]
    pub flags: RenderFlags,
    /// Print one line of JSON: frames, size, milliseconds per frame.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct ViewArgs {
    #[command(flatten)]
    pub input: InputArgs,
    #[command(flatten)]
    pub flags: RenderFlags,
    /// Drive the viewer from a file of commands (drag DX DY, wheel N, key NAME,
    /// resize W H, wait MS, screenshot FILE; one a line, # comments), then exit.
    #[arg(long, value_name = "FILE")]
    pub script: Option<PathBuf>,
    /// After the script (or at the first frame without one), write the current rendering here as PNG and exit.
    #[arg(long, value_name = "FILE.png")]
    pub screenshot: Option<PathBuf>,
    /// Frames per second of 4-D playback, 1..=100.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=100), default_value_t = 10)]
    pub fps: u32,
}

#[derive(Subcommand, Debug)]
pub enum Experiment {
    /// Section 6.1: the voxelised sphere, gradient and cubic shading with and without a table, against exact normals.
    Sphere(SphereArgs),
    /// Angular error of every estimator and table against exact normals, on box-edged (partial-volume) and Gaussian-blurred spheres of several radii and centres.
    Normals(NormalsArgs),
}

#[derive(Args, Debug)]
pub struct SphereArgs {
    /// Voxels per edge, 8..=512.
    #[arg(long, value_parser = clap::value_parser!(u32).range(8..=512), default_value_t = 64)]
    pub size: u32,
    /// Sub-points per voxel edge, 1..=64.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=64), default_value_t = 16)]
    pub supersample: u32,
    /// Sphere radius in voxels (default 3/8 of --size).
    #[arg(long, value_parser = parse_radius)]
    pub radius: Option<f64>,
    /// Opacity threshold, 0..=255 (1: every voxel the surface passes through).
    #[arg(long, value_parser = clap::value_parser!(u8), default_value_t = 1)]
    pub threshold: u8,
    /// Direction toward the light (default: toward the viewer, 0,0,-1).
    #[arg(long, value_name = "X,Y,Z", value_parser = parse_direction, allow_hyphen_values = true, default_value = "0,0,-1")]
    pub light: [f64; 3],
    /// Ambient term, 0..=1.
    #[arg(long, value_parser = parse_unit, default_value_t = 0.0)]
    pub ambient: f64,
    /// Diffuse term, 0..=1.
    #[arg(long, value_parser = parse_unit, default_value_t = 1.0)]
    pub diffuse: f64,
    /// Table bits per component, 3..=8 (5: the paper's 15-bit table).
    #[arg(long, value_parser = clap::value_parser!(u32).range(3..=8), default_value_t = 5)]
    pub lut_bits: u32,
    /// Table index.
    #[arg(long, value_enum, default_value = "msb")]
    pub index: Index,
    /// Pixels per voxel, 0.25..=8 (1: one pixel per voxel, no 2-D resampling).
    #[arg(long, value_parser = parse_experiment_zoom, default_value_t = 1.0)]
    pub zoom: f64,
    /// Write Figures 6 and 10 and the difference images here as PNG.
    #[arg(long, value_name = "DIR")]
    pub out_dir: Option<PathBuf>,
    /// Print a JSON array of rows instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Threads; the numbers do not depend on it.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=256))]
    pub threads: Option<u32>,
}

#[derive(Args, Debug)]
pub struct NormalsArgs {
    /// Sub-points per voxel edge of the box-edged spheres, 1..=64.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=64), default_value_t = 16)]
    pub supersample: u32,
    /// Standard deviation of the blurred edge in voxels, 0.25..=4.
    #[arg(long, value_name = "SIGMA", value_parser = parse_edge_sigma, default_value_t = 1.0)]
    pub edge_sigma: f64,
    /// Opacity threshold, 0..=255.
    #[arg(long, value_parser = clap::value_parser!(u8), default_value_t = 128)]
    pub threshold: u8,
    /// Estimators to measure (repeat the flag); every named one when absent.
    #[arg(long = "estimator", value_name = "NAME", value_parser = parse_estimator)]
    pub estimators: Vec<GradientEstimator>,
    /// Also time each estimator's gradient field (ns per voxel, one thread, 128³): not deterministic.
    #[arg(long)]
    pub cost: bool,
    /// Print a JSON array of rows instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Threads; the angles do not depend on it.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=256))]
    pub threads: Option<u32>,
}

fn parse_edge_sigma(s: &str) -> Result<f64, String> {
    s.parse::<f64>()
        .ok()
        .filter(|v| (0.25..=4.0).contains(v))
        .ok_or_else(|| "expected a number in 0.25..=4".to_string())
}

#[derive(Args, Debug)]
pub struct HwsimArgs {
    #[command(flatten)]
    pub input: InputArgs,
    /// Gradient estimator: central, cubic (prewitt), sobel, scharr, zucker-hummel, weights:A,E,C (3×3×3 side weights on the axis, edges and corners, each 0..=255), binomial5, farid5 or gaussian5[:SIGMA] (5×5×5, SIGMA 0.5..=2).
    #[arg(long, value_name = "NAME", value_parser = parse_estimator, default_value = "cubic")]
    pub estimator: GradientEstimator,
    /// Clock period in ns (the paper's ripple-carry triple input adder: 8), 0.01..=1000.
    #[arg(long, value_name = "F", value_parser = parse_clock, default_value_t = 8.0)]
    pub clock_ns: f64,
    /// Processing elements, each given an equal slab of planes, 1..=1024.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=1024), default_value_t = 1)]
    pub pes: u32,
    /// Shading table size in index bits (9, 12, 15, 18, 21, 24), as for
    /// `render` and with its default (21, block-float); 15 with `--index
    /// msb` is the paper's table.
    #[arg(long, value_parser = parse_lut, default_value = "21", conflicts_with = "lut_bits")]
    pub lut: Option<u32>,
    /// Table bits per gradient component, 3..=8 (instead of --lut).
    #[arg(long, value_name = "B", value_parser = clap::value_parser!(u32).range(3..=8))]
    pub lut_bits: Option<u32>,
    /// Table index.
    #[arg(long, value_enum, default_value = "block-float")]
    pub index: Index,
    /// Voxels with grey value >= T count as opaque, 0..=255 or auto.
    #[arg(long, value_name = "T|auto", value_parser = parse_threshold, default_value = "auto")]
    pub threshold: Threshold,
    /// Write the shading table as the RTL's ROM reads it ($readmemh: a hex byte a line).
    #[arg(long, value_name = "FILE.hex")]
    pub write_table: Option<PathBuf>,
    /// Also run the Verilog (crates/volshade-hw/rtl) under Verilator and compare its outputs with the model on every clock.
    #[arg(long)]
    pub rtl: bool,
    /// Write a VCD waveform (GTKWave) of the window, stage registers and outputs; volumes up to 32768 voxels.
    #[arg(long, value_name = "FILE.vcd")]
    pub vcd: Option<PathBuf>,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct InfoArgs {
    /// A volume file, DICOM directory or generated volume.
    pub input: String,
    #[command(flatten)]
    pub file: FileArgs,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct ConvertArgs {
    /// A volume file, DICOM directory or generated volume.
    pub input: String,
    #[command(flatten)]
    pub file: FileArgs,
    /// Output: .nii, .nii.gz, .nrrd, .nhdr (+ NAME.nhdr.raw), .mhd (+ NAME.mhd.raw), .mha, .den or .raw; - writes raw samples to standard output.
    #[arg(short, long, value_name = "FILE")]
    pub output: PathBuf,
    /// Write the windowed 8-bit grey values (one time point) instead of the stored samples.
    #[arg(long)]
    pub grey: bool,
}

#[derive(Args, Debug)]
pub struct GradientArgs {
    #[command(flatten)]
    pub input: InputArgs,
    /// Output NIfTI-1 file (.nii or .nii.gz).
    #[arg(short, long, value_name = "FILE.nii.gz")]
    pub output: PathBuf,
    /// Gradient estimator: central, cubic (prewitt), sobel, scharr, zucker-hummel, weights:A,E,C (3×3×3 side weights on the axis, edges and corners, each 0..=255), binomial5, farid5 or gaussian5[:SIGMA] (5×5×5, SIGMA 0.5..=2).
    #[arg(long, value_name = "NAME", value_parser = parse_estimator, default_value = "farid5")]
    pub estimator: GradientEstimator,
    /// Print one line of JSON: dimensions, component range, milliseconds.
    #[arg(long)]
    pub json: bool,
}

fn parse_turntable(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v != 0.0 && (-3600.0..=3600.0).contains(&v) => Ok(v),
        _ => Err("expected degrees in -3600..=3600, not 0".into()),
    }
}

fn parse_clock(s: &str) -> Result<f64, String> {
    parse_in_range(s, 0.01, 1000.0, "0.01..=1000")
}

fn parse_radius(s: &str) -> Result<f64, String> {
    parse_in_range(s, 1.0, 1024.0, "1..=1024 voxels")
}

fn parse_experiment_zoom(s: &str) -> Result<f64, String> {
    parse_in_range(s, 0.25, 8.0, "0.25..=8")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clap_errors_become_one_line() {
        let e = Cli::try_parse_from(["volshade", "render", "-o", "x.png", "--estimator", "foo"])
            .unwrap_err();
        let line = one_line(&e.render().to_string());
        assert!(!line.contains('\n'));
        assert!(
            line.contains("--estimator") && line.contains("central, cubic"),
            "{line}"
        );
    }
}
